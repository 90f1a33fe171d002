"""Programs: the network program (network_program) and its branch store, the single-beam
program (single_beam), the study over seeds (study) and the resource estimate (budget)."""
