"""The paper's analysis (SPEC §11): statistics, tables, the report and its page."""
