"""Leaderboard (suite x policies x seeds, local or Ray) and the speed benchmarks of the project."""
