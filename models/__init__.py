"""The MJCF models, one folder each: package data of dtdc_twin (see ``dtdc_twin.paths``)."""
