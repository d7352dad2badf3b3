"""agv-nav services: global planner, local DWA, shared node plumbing, benchmarks."""
