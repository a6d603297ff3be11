"""The job worker: claims jobs from the database and runs their service functions."""
