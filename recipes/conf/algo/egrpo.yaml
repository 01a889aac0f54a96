# EGR-PO (Huang et al., CoRL 2024): pi_h subgoals for the low-level policy plus the guiding critic Q_g.
name: egrpo
