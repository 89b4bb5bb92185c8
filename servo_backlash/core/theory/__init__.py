"""The paper's analyses: the transient half cycle (eqs. 15-28), describing functions
(eqs. 5-13) and the exact limit cycle, with their root finding."""
