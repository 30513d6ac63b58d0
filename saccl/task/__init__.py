"""The task: scenarios and cases, test-set files, and the Gymnasium env ``RadSearchEnv`` (``saccl.task.env``)."""
