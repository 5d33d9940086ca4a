"""Physics: pure, batch-first torch functions for channels, rates and mobility.

One set of equations serves the batched simulator, the environments, the baselines and the tests.
"""
