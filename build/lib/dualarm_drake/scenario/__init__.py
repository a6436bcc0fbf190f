"""Layer 2: the scenario as pure data: schema, YAML reading, checks, stochastic draws."""
