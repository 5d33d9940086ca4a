# marl_aris BenchMARL task: the paper's point (configs/paper.yaml) with per-entity agents (marl_aris.benchmarl).
# overrides: marl_aris config keys on top of the task's scenario, as `marl-aris --set` takes them;
# from BenchMARL's command line: +task.overrides.scenario.slots=32
overrides: {}
