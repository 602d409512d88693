"""The one error a report raises for its own inputs, shared by every module that reads them."""


class ReportError(ValueError):
    """An input of the report other than the bag is unusable; the message says which."""
