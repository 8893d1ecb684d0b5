"""hybridnav: crowd navigation for mobile service robots."""
