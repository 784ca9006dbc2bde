"""GS-PKNN."""
