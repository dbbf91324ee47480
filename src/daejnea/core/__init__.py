"""What every layer uses: the exceptions (:mod:`~daejnea.core.errors`), the checks of inputs
(:mod:`~daejnea.core.checks`) and the rigid-body geometry helpers, rotations included
(:mod:`~daejnea.core.geometry`)."""
