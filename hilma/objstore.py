"""An S3-compatible object store under one `s3://BUCKET/PREFIX` (boto3): get, put (conditional), delete
(conditional), list, copy, file transfers, and a check that it is reachable and honours conditional requests.

Keys are given relative to the prefix (`jobs/HASH/result.json`). Credentials come from the environment (boto3's
chain: AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY, AWS_PROFILE, an instance role), never from a profile.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from hilma.errors import HilmaUserError
from hilma.spec.runner import ArtifactStoreSpec

DEFAULT_REGION = "us-east-1"  # [choice] what boto3 needs to sign a request where the environment names none
CONNECT_TIMEOUT_S = 5.0  # an endpoint that does not answer is one line within seconds, not minutes of retries
READ_TIMEOUT_S = 120.0  # a big checkpoint's part
SINGLE_PUT_BYTES = 8 << 20  # files up to this size go in one PUT; bigger ones in parts (boto3's transfer)
PROBE_PREFIX = ".hilma/probe/"  # where check() tries conditional writes (each probe removes its key)


class ObjectStoreError(OSError):
    """The store did not answer or refused a request (network, credentials, a server error). An OSError: a lease
    renewal that meets one retries (hilma.run.lease.Heartbeat), a job that meets one fails with it."""


@dataclass(frozen=True)
class Blob:
    data: bytes
    etag: str
    modified: float  # the store's clock, seconds since the epoch


@dataclass(frozen=True)
class ObjectInfo:
    key: str  # relative to the store's prefix
    size: int
    etag: str
    modified: float


def _client_error_code(exc: Exception) -> str:
    return str(getattr(exc, "response", {}).get("Error", {}).get("Code", ""))


# A conditional request that lost: 412 PreconditionFailed; AWS answers 409 ConditionalRequestConflict to a
# conditional write racing another one on the same key.
_LOST = {"PreconditionFailed", "412", "ConditionalRequestConflict", "409"}
_MISSING = {"NoSuchKey", "404", "NotFound"}


class ObjectStore:
    """One bucket prefix. The boto3 client is made on first use (an ObjectStore pickles without it, for Ray)."""

    def __init__(self, spec: ArtifactStoreSpec):
        if not spec.is_object_store:
            raise ValueError(f"{spec.url}: not an s3:// URL")
        self.spec = spec
        self.bucket = spec.bucket
        self.prefix = spec.prefix
        self._client = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_client": None}

    @property
    def url(self) -> str:
        return self.spec.url

    def url_of(self, key: str) -> str:
        return f"s3://{self.bucket}/{self.prefix}{key}"

    @property
    def client(self):
        if self._client is None:
            import boto3
            from botocore.config import Config

            config = Config(connect_timeout=CONNECT_TIMEOUT_S, read_timeout=READ_TIMEOUT_S,
                            retries={"max_attempts": 3, "mode": "standard"},
                            # an endpoint (MinIO, moto) serves buckets as paths, not as host names
                            s3={"addressing_style": "path" if self.spec.endpoint_url else "auto"})
            region = self.spec.region or os.environ.get("AWS_REGION") or os.environ.get("AWS_DEFAULT_REGION") \
                or DEFAULT_REGION
            self._client = boto3.session.Session().client("s3", endpoint_url=self.spec.endpoint_url,
                                                           region_name=region, config=config)
        return self._client

    def _call(self, what: str, fn, **kwargs):
        """A request; transport and server failures as ObjectStoreError (botocore's own are not OSErrors)."""
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            return fn(Bucket=self.bucket, **kwargs)
        except ClientError:
            raise  # the callers tell a lost condition or a missing key from a failure
        except BotoCoreError as exc:
            raise ObjectStoreError(f"{what} {self.url}: {type(exc).__name__}: {exc}") from exc

    # ---------------------------------------------------------------- objects

    def get(self, key: str) -> Blob | None:
        from botocore.exceptions import ClientError

        from botocore.exceptions import BotoCoreError

        try:
            r = self._call("get", self.client.get_object, Key=self.prefix + key)
            return Blob(r["Body"].read(), r["ETag"], r["LastModified"].timestamp())
        except ClientError as exc:
            if _client_error_code(exc) in _MISSING:
                return None
            raise ObjectStoreError(f"get {self.url_of(key)}: {exc}") from exc
        except BotoCoreError as exc:  # the body's transfer cut short
            raise ObjectStoreError(f"get {self.url_of(key)}: {type(exc).__name__}: {exc}") from exc

    def put(self, key: str, data: bytes, *, if_none_match: bool = False, if_match: str | None = None) -> str | None:
        """Write `data` (atomically: readers see the old object or the new one); with `if_none_match` only if no
        object is there, with `if_match` only if the object is still that ETag. The new ETag, or None where the
        condition failed."""
        from botocore.exceptions import ClientError

        extra = {"IfNoneMatch": "*"} if if_none_match else {}
        if if_match is not None:
            extra["IfMatch"] = if_match
        try:
            return self._call("put", self.client.put_object, Key=self.prefix + key, Body=data, **extra)["ETag"]
        except ClientError as exc:
            code = _client_error_code(exc)
            if extra and (code in _LOST or (if_match is not None and code in _MISSING)):
                return None
            raise ObjectStoreError(f"put {self.url_of(key)}: {exc}") from exc

    def delete(self, key: str, if_match: str | None = None) -> bool:
        """Remove the object (only if it is still ETag `if_match`, where given); False where that condition
        failed or, with one, the object was gone."""
        from botocore.exceptions import ClientError

        extra = {"IfMatch": if_match} if if_match is not None else {}
        try:
            self._call("delete", self.client.delete_object, Key=self.prefix + key, **extra)
            return True
        except ClientError as exc:
            if extra and _client_error_code(exc) in _LOST | _MISSING:
                return False
            raise ObjectStoreError(f"delete {self.url_of(key)}: {exc}") from exc

    def copy(self, src: str, dst: str) -> bool:
        """Server-side copy; False if `src` is not there."""
        from botocore.exceptions import ClientError

        try:
            self._call("copy", self.client.copy_object, Key=self.prefix + dst,
                       CopySource={"Bucket": self.bucket, "Key": self.prefix + src})
            return True
        except ClientError as exc:
            if _client_error_code(exc) in _MISSING:
                return False
            raise ObjectStoreError(f"copy {self.url_of(src)} to {dst}: {exc}") from exc

    def list(self, key_prefix: str) -> list[ObjectInfo]:
        """Every object under `key_prefix`, keys relative to the store's prefix."""
        from botocore.exceptions import ClientError

        out: list[ObjectInfo] = []
        try:
            pages = self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket,
                                                                           Prefix=self.prefix + key_prefix)
            for page in self._pages(pages):
                for o in page.get("Contents", []):
                    out.append(ObjectInfo(o["Key"][len(self.prefix):], int(o["Size"]), o["ETag"],
                                          o["LastModified"].timestamp()))
        except ClientError as exc:
            raise ObjectStoreError(f"list {self.url_of(key_prefix)}: {exc}") from exc
        return out

    def folders(self, key_prefix: str) -> list[str]:
        """The names one level below `key_prefix` (`pretrained/` -> ["go1_trot", ...])."""
        from botocore.exceptions import ClientError

        names: list[str] = []
        try:
            pages = self.client.get_paginator("list_objects_v2").paginate(
                Bucket=self.bucket, Prefix=self.prefix + key_prefix, Delimiter="/")
            for page in self._pages(pages):
                start = len(self.prefix + key_prefix)
                names += [p["Prefix"][start:].rstrip("/") for p in page.get("CommonPrefixes", [])]
        except ClientError as exc:
            raise ObjectStoreError(f"list {self.url_of(key_prefix)}: {exc}") from exc
        return names

    def _pages(self, pages):
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            yield from pages
        except ClientError:
            raise
        except BotoCoreError as exc:
            raise ObjectStoreError(f"list {self.url}: {type(exc).__name__}: {exc}") from exc

    # ---------------------------------------------------------------- files

    def upload(self, path: Path, key: str) -> str:
        """A local file as object `key` (a multipart upload for big files: the object appears only once whole);
        its ETag."""
        from boto3.exceptions import Boto3Error
        from botocore.exceptions import BotoCoreError, ClientError

        path = Path(path)
        if path.stat().st_size <= SINGLE_PUT_BYTES:
            etag = self.put(key, path.read_bytes())
            assert etag is not None  # an unconditional put
            return etag
        try:
            self.client.upload_file(str(path), self.bucket, self.prefix + key)
            return self._call("head", self.client.head_object, Key=self.prefix + key)["ETag"]
        except (ClientError, BotoCoreError, Boto3Error) as exc:
            raise ObjectStoreError(f"upload {path} to {self.url_of(key)}: {exc}") from exc

    def download(self, key: str, path: Path) -> str | None:
        """Object `key` into `path`, atomically (a temporary file renamed in: a transfer cut short leaves the old
        file, never half a new one); its ETag, or None if there is no such object."""
        from botocore.exceptions import ClientError

        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            r = self._call("get", self.client.get_object, Key=self.prefix + key)
        except ClientError as exc:
            if _client_error_code(exc) in _MISSING:
                return None
            raise ObjectStoreError(f"get {self.url_of(key)}: {exc}") from exc
        from botocore.exceptions import BotoCoreError

        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                shutil.copyfileobj(r["Body"], f, 1 << 20)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BotoCoreError as exc:
            Path(tmp).unlink(missing_ok=True)
            raise ObjectStoreError(f"get {self.url_of(key)}: {type(exc).__name__}: {exc}") from exc
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return r["ETag"]

    # ---------------------------------------------------------------- the check before a run

    def check(self, where: Callable[[tuple], str] = lambda field: "runner") -> None:
        """One line (a HilmaUserError) where the store cannot serve hilma: not reachable, no credentials, no such
        bucket, or conditional requests not honoured (the job leases rely on them: If-None-Match: * creates a
        lease only where there is none, If-Match replaces or deletes it only if unchanged)."""
        from botocore.exceptions import BotoCoreError, ClientError, EndpointConnectionError, NoCredentialsError

        def problem(field: str, message: str) -> HilmaUserError:
            return HilmaUserError(f"{where(('artifact_store', field))}: artifact_store.{field}: {message}")

        endpoint = self.spec.endpoint_url or "AWS S3"
        try:
            self.client.head_bucket(Bucket=self.bucket)
        except NoCredentialsError:
            raise problem("url", f"no credentials for {self.url} in the environment (AWS_ACCESS_KEY_ID and "
                                 "AWS_SECRET_ACCESS_KEY, or AWS_PROFILE)") from None
        except ClientError as exc:
            code = _client_error_code(exc)
            if code in {"404", "NoSuchBucket", "NotFound"}:
                raise problem("url", f"no bucket {self.bucket!r} at {endpoint}") from None
            raise problem("url", f"{self.url} at {endpoint} refused access ({code}: check the credentials in "
                                 "the environment)") from None
        except (EndpointConnectionError, BotoCoreError) as exc:
            field = "endpoint_url" if self.spec.endpoint_url else "url"
            raise problem(field, f"cannot reach the object store at {endpoint}: {type(exc).__name__}") from None
        key = f"{PROBE_PREFIX}{uuid.uuid4().hex}"
        try:
            etag = self.put(key, b"1", if_none_match=True)
            honoured = (etag is not None and self.put(key, b"2", if_none_match=True) is None
                        and self.put(key, b"3", if_match='"0"') is None and not self.delete(key, if_match='"0"'))
            if etag is not None:
                self.delete(key)
        except ObjectStoreError as exc:
            raise problem("url", f"{self.url} refused a write ({exc})") from None
        if not honoured:
            raise problem("url", f"the object store at {endpoint} does not honour conditional requests "
                                 "(If-None-Match / If-Match on PUT and DELETE), which hilma's job leases need")
