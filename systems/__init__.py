"""Drake LeafSystems of sonographer: thin adapters around the pure algorithms, with documented ports."""
