# The expert whole-body MINCO planner and its verification in MuJoCo (stage plan).
name: wholebody
record_every: 25  # physics steps (2 ms) between recorded states: 50 ms, so 0.25 s windows fall on it
settle: 0.5  # s held at the final reference after the plan ends
perturb: 0.05  # m, peak base offset the controller tracks during the approach (DART-style demos; 0: off)
