"""Driver-centred risk quantification (the paper's Section IV). Pure numerics."""
