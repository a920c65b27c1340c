"""The paper's 20 x 20 grid-world benchmark (Table 1): Q-learning, ME-IRL, PTR and GPSR."""
