"""The blockworld simulator Robo (Sect. 3) and what is built from it: rewards, realizations, symmetry,
families of worlds, extension by similar readings, sampling and the Gymnasium environment."""
