"""Learners: the offline stage (V and pi_h), the online low-level learner, GCSL, and the online loop."""
