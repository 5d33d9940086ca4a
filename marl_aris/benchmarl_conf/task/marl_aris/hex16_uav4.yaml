# marl_aris BenchMARL task: the hex-16/4 scale-out point (configs/hex16_uav4.yaml) (marl_aris.benchmarl).
# overrides: marl_aris config keys on top of the task's scenario, as `marl-aris --set` takes them;
# from BenchMARL's command line: +task.overrides.scenario.slots=32
overrides: {}
