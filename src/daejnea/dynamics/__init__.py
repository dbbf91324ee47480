"""The dynamics: the one Newton-Euler recursion of any derivative order (:mod:`~daejnea.dynamics.recursion`),
the elastic joints' EJNEA on it (:mod:`~daejnea.dynamics.elastic`), and the object's dynamics with the load
distribution between the hands (:mod:`~daejnea.dynamics.object`)."""
