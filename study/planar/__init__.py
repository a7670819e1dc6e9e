"""The paper's Section 3 simulation: a point robot in the vertical plane, its exact planner,
simulated optimal and noisy humans, and the loop that lets them teach the three learners."""
