"""Console tools: launcher, orchestrator, replay, analysis, identification, comparison."""
