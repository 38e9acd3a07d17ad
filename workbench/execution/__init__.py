"""Executing scoops: the policy interface, the learned / planner / hybrid policies, the env (Gymnasium's API)
and the real-time loop that drives it."""
