import lierl_worker  # noqa: F401  (registers the environments)
