"""The paper itself: its printed numbers, its experiments, its open readings scored, its lost figures recovered."""
