import hypothesis.strategies as st
from hypothesis import settings

from robo.blockworld import SIZE, World

settings.register_profile("robo", max_examples=40, deadline=None)
settings.load_profile("robo")

cells = st.tuples(st.integers(0, SIZE - 1), st.integers(0, SIZE - 1))
worlds = st.sets(cells, max_size=12).map(lambda s: World(tuple(s)))
