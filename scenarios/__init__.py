"""The shipped scenarios, one folder per machine: package data of dtdc_twin (see
``dtdc_twin.paths``)."""
