"""The ``hamcheck`` command line (click). Start-up imports only click and this package."""
