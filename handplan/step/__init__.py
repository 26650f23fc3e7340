"""One planning step: its state, objective terms, limits, the step QP (joint and split), mode selection and the QP
backends (on model and geometry)."""
