"""The pneumatic arm plant in CasADi: parameters, valve, chambers, arm, assembly, trim,
linearisation, exact discretisation, reference simulation and the Modelica writer."""
