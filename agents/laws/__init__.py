"""Example laws keeping the agent contract (``agents/contract.py``), from the
event-triggered consensus literature; ``docs/write-your-own-law.md`` walks through one.

- ``consensus.EventConsensus``: single integrators, average consensus with an exponentially
  decaying and/or state-dependent trigger threshold (Seyboth et al. 2013; Dimarogonas et al. 2012).
- ``double_integrator.EventDoubleIntegrator``: double integrators, position and velocity
  consensus with model-based broadcast estimates (Seyboth et al. 2013, Section 5).
"""
