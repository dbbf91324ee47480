"""Planning a task: the object's desired trajectories (:mod:`~daejnea.planning.trajectory`, through waypoints
:mod:`~daejnea.planning.waypoints`), the closed
chain's high-order inverse kinematics (:mod:`~daejnea.planning.ik`), the planner that turns them into
the DA-EJNEA plan (:mod:`~daejnea.planning.planner`), and the time scaling of a task under the drives' limits
(:mod:`~daejnea.planning.time_scaling`)."""
