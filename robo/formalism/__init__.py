"""The paper's formalism (Sects. 2, 4-8): environments, MDPs, policies, utility, extension, generalization.

It knows nothing of the blockworld: every function here takes arrays and MDPs.
"""
