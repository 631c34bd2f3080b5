/* placeholder probe: returns the ABI version of this library */
int wam_native_abi(void) { return 1; }
