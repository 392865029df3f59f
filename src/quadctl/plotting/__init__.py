"""The paper's figures and animations; plots only read results, they never simulate."""
