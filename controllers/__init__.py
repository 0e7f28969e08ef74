"""Controllers of thesis chapter 4: design code (python-control), pure control laws, FMU shells."""
