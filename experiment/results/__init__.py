"""Results: the paper's statistics, the report, the headless demo table, tick files."""
