"""Planning a task: the object's desired trajectories (:mod:`~daejnea.planning.trajectory`, through waypoints
:mod:`~daejnea.planning.waypoints`), the closed
chain's high-order inverse kinematics (:mod:`~daejnea.planning.ik`), and the planner that turns them into
the DA-EJNEA plan (:mod:`~daejnea.planning.planner`)."""
