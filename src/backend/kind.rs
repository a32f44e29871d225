//! The backends as a closed set of names (a leaf: the grid's `[backend]` table names one without
//! depending on the backends themselves).

crate::choices::choices! {
    /// The backends: what a grid's `[backend] name` and `lierl run --backend` accept. A new backend
    /// is a variant here and its module; `backend::create`'s match makes the compiler ask for the rest.
    Kind, "backend" { Local = "local", Slurm = "slurm" }
}
