"""Planning core: pure numpy computation, no I/O.

kinematics (eqs 1-7), obstacles and the minimum pseudo distance (eqs 11-13), the dynamic window
(eqs 8-10), the marine predators algorithm (eqs 16-22), global and local planners, the safety
filter (eqs 14-15), and the controller whose `step` is the project's only control path.
"""
