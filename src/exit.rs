//! Exit codes by kind of failure: the one statement of them (main maps every outcome through here;
//! docs/usage.md and `lierl --help` list them). 0 success; 1 a job failed; 2 bad input (a grid, a flag, a
//! results directory that cannot be this sweep's); 3 the time budget ended with jobs left; 4 the
//! environment failed (a cluster command, the disk, permissions); 130 interrupted (Ctrl-C, SIGTERM).

use std::io::ErrorKind;

pub const JOBS_FAILED: u8 = 1;
pub const BAD_INPUT: u8 = 2;
pub const OUT_OF_TIME: u8 = 3;
pub const ENVIRONMENT: u8 = 4;
pub const INTERRUPTED: u8 = 130;

/// A failure of what lierl runs on rather than of what it was given: a cluster command that failed
/// or is missing, a full disk, a permission. Exit 4.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct EnvironmentError(pub String);

/// The exit code of an error that ended a command: the environment's (4) where any cause in its chain
/// is an [`EnvironmentError`] or an I/O error of the machine (no space, no permission, a read-only
/// file system), else bad input (2).
pub fn code_of(error: &anyhow::Error) -> u8 {
    let machine = |kind: ErrorKind| {
        matches!(
            kind,
            ErrorKind::PermissionDenied
                | ErrorKind::StorageFull
                | ErrorKind::ReadOnlyFilesystem
                | ErrorKind::QuotaExceeded
                | ErrorKind::FileTooLarge
                | ErrorKind::ResourceBusy
                | ErrorKind::OutOfMemory
        )
    };
    for cause in error.chain() {
        if cause.downcast_ref::<EnvironmentError>().is_some() {
            return ENVIRONMENT;
        }
        if cause.downcast_ref::<std::io::Error>().is_some_and(|e| machine(e.kind())) {
            return ENVIRONMENT;
        }
        if let Some(crate::store::StoreError::Io { error, .. }) = cause.downcast_ref::<crate::store::StoreError>() {
            if machine(error.kind()) {
                return ENVIRONMENT;
            }
        }
    }
    BAD_INPUT
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_are_told_apart_by_kind() {
        let bad = anyhow::anyhow!("grid.toml: unknown task");
        assert_eq!(code_of(&bad), BAD_INPUT);
        let full = anyhow::Error::from(std::io::Error::from(ErrorKind::StorageFull)).context("writing figures/x.png");
        assert_eq!(code_of(&full), ENVIRONMENT);
        let missing = anyhow::Error::from(std::io::Error::from(ErrorKind::NotFound)).context("reading grid.toml");
        assert_eq!(code_of(&missing), BAD_INPUT);
        let sbatch = anyhow::Error::from(EnvironmentError("sbatch failed".into())).context("submitting");
        assert_eq!(code_of(&sbatch), ENVIRONMENT);
        let store = anyhow::Error::from(crate::store::StoreError::Io {
            path: "r/job.json".into(),
            error: std::io::Error::from(ErrorKind::PermissionDenied),
        });
        assert_eq!(code_of(&store), ENVIRONMENT);
    }
}
