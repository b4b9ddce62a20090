"""The paper's protocol (Section IV): trials planned and run, per-trial
analysis, statistics, the report's tables and figures."""
