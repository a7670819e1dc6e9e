"""The paper's figures regenerated from recorded data (matplotlib, PNG and PDF).

Every plot function takes an optional matplotlib ``Axes`` and returns it."""
