"""Head Take's operators: each is a thin layer that validates, calls core/ and reports."""
