"""Multi-agent learners (HATRPO-UCB / HATRPO, MAPPO, IPPO, MADDPG) and trust-region maths."""
