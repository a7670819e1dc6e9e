"""The post-condition questionnaire: its items (as in the protocol's
``[[questionnaire.items]]``), and how answers are collected from real or simulated people."""
