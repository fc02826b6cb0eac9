/* A stand-in bcryptprimitives.dll for Wine 8, which lacks it: Rust's standard library on
 * Windows imports ProcessPrng from it (every Windows 8 and later has it, as a KnownDLL, so on
 * real Windows this file is never loaded). Put next to the test driver; it fills the buffer
 * from RtlGenRandom (advapi32's SystemFunction036), which Wine has. Test use only. */
#include <windows.h>

BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T len) {
    while (len > 0) {
        ULONG chunk = len > 0x40000000 ? 0x40000000 : (ULONG)len;
        if (!SystemFunction036(data, chunk)) return FALSE;
        data += chunk;
        len -= chunk;
    }
    return TRUE;
}
