apiVersion: v1
kind: Namespace
metadata:
  name: lit-serve
