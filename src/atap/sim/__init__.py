"""PyBullet simulation world with ground-truth affordances. Imported only by eval, episode and tests."""
