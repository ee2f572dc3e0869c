"""Hazard reasoning: ontology categories, semantic map, fusion rules, severity."""
