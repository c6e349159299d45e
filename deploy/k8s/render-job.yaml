# A Kubernetes Indexed Job rendering one animation: pod I of `completions`
# renders frames k of the range with k mod N == I. `--shard auto` reads
# JOB_COMPLETION_INDEX, which Kubernetes sets in each pod; the count is not
# in the environment, so --shard-count must equal `completions` (a test
# checks that it does). `--skip-existing` lets a retried pod resume.
#
#   kubectl apply -f deploy/k8s/render-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: vkmarch-orbit
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 4
  backoffLimitPerIndex: 2
  maxFailedIndexes: 8
  template:
    spec:
      restartPolicy: Never
      # Kubernetes sends SIGTERM first: vkmarch stops after the tile in
      # flight and exits 143, leaving only whole frames.
      terminationGracePeriodSeconds: 60
      containers:
        - name: vkmarch
          # Built from deploy/Containerfile.
          image: vkmarch:latest
          args:
            - render
            - /scenes/orbit.toml
            - --frames=0..240
            - --shard=auto
            - --shard-count=8
            - --skip-existing
            - --output=/renders/frame_####.exr
            - --png=/renders/frame_####.png
          volumeMounts:
            - name: scenes
              mountPath: /scenes
              readOnly: true
            - name: renders
              mountPath: /renders
          resources:
            limits:
              cpu: "4"
              memory: 4Gi
      volumes:
        - name: scenes
          configMap:
            name: vkmarch-scenes
        - name: renders
          persistentVolumeClaim:
            claimName: vkmarch-renders
