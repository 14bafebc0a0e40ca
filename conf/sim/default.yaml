seed: 7
placements: 5
