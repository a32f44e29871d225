//! The `lierl` command line: `run`, `plan`, `status`, `report`, `show`, `eval`, `cancel`, `schema`, `completions`. Errors are mapped to
//! exit codes here only, by kind (`lierl::exit`): 0 success, 1 some jobs failed, 2 bad input (a bad
//! grid file, a results directory in use or holding other settings), 3 the time budget (`run
//! --time-budget`) ended before every job had run, 4 the environment failed (a cluster command, the
//! disk, permissions), 130 interrupted.
//! The words are `cli`'s, the commands `commands`'s.

use std::process::ExitCode;

use clap::Parser;

mod cli;
mod commands;

use cli::{Cli, Command, PlanArgs};
use commands::BadInput;
use commands::{cancel::cancel, eval::eval, plan::plan, report::report, run::{checked_queue, run}, runtime, show::show, status::status};

fn main() -> ExitCode {
    if std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()) {
        console::set_colors_enabled(false);
        console::set_colors_enabled_stderr(false);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Status(args) => status(args),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut <Cli as clap::CommandFactory>::command(), "lierl", &mut std::io::stdout());
            Ok(ExitCode::SUCCESS)
        }
        Command::Run(args) if args.dry_run => checked_queue(&args).and_then(|_| plan(PlanArgs {
            grids: args.grids,
            queue: args.queue,
            json: false,
            jobs: false,
            calibrate: false,
        })),
        Command::Run(args) => {
            if args.tensorboard {
                // SAFETY: set before the runtime and any other thread start; the workers inherit it.
                unsafe { std::env::set_var("LIERL_TENSORBOARD", "1") };
            }
            runtime().and_then(|rt| rt.block_on(run(args)))
        }
        Command::Plan(args) => plan(args),
        Command::Schema { markdown } => {
            lierl::out!("{}", if markdown { lierl::schema::markdown() } else { lierl::schema::json() });
            Ok(ExitCode::SUCCESS)
        }
        Command::Report(args) => report(args),
        Command::Cancel(args) => cancel(args),
        Command::Show(args) => show(args),
        Command::Eval(args) => eval(args),
    };
    match result {
        Ok(code) => code,
        Err(BadInput(e)) => {
            lierl::errln!("error: {e:#}");
            ExitCode::from(lierl::exit::code_of(&e))
        }
    }
}
